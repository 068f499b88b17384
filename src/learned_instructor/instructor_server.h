// instructor_server.h — `demian instructor-server`: a LearnedInstructor behind an OpenAI-compatible
// chat-completions endpoint, so it is reached exactly like a vLLM-served fine-tuned VLM (the
// `openai` instruction source, serve/instructor.h).
//
// Routes: GET /healthz -> {"status":"ok"}; GET /v1/models -> the one model; POST
// /v1/chat/completions (or /chat/completions). The request is the openai source's: the last user
// message's content is a string (the task) or a list of parts — at most three image_url parts
// whose url is a data:image/jpeg or data:image/png base64 URL (other URLs are not fetched), and
// text parts (joined by newlines: the task). "temperature" (0..2; 0 or absent = the server's
// default decoding), "seed" (sampled decoding), "max_tokens" (>= 1), "n" (1 only) and "stream"
// (false only) are honoured or checked; other fields are ignored. The reply is a chat.completion
// whose message content is the annotation ("" = abstain), finish_reason "stop", and usage
// {prompt_tokens (image + task tokens), completion_tokens, total_tokens}.
// Errors are OpenAI-style {"error": {"message", "type", "param", "code"}}: 400
// invalid_request_error for a malformed request (naming the field), 404 for an unknown route, 405
// for a wrong method, 413 for a body over max_body_bytes, 500 server_error when inference fails.
//
// Threading: one network thread (asynchronous I/O); inference runs on it, so requests are
// answered one at a time. Idle connections are closed after 60 s. Ownership: the server borrows
// the instructor, which must outlive it.
#pragma once

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "common/status.h"
#include "learned_instructor/instructor.h"

namespace demian::learned_instructor {

struct InstructorServerOptions {
  std::string host = "127.0.0.1";
  uint16_t port = 8002;  // 0 = a free port
  size_t max_body_bytes = 16u << 20;
  std::string model = "demian-learned-instructor";  // the id /v1/models lists and replies echo
};

struct HttpAnswer {
  int status = 200;
  std::string body;  // JSON
};

// One request, without the network (tests call it directly).
HttpAnswer HandleInstructorRequest(LearnedInstructor& instructor, const InstructorServerOptions& options,
                                   const std::string& method, const std::string& target, const std::string& body);

class InstructorServer {
 public:
  // Errors: InvalidArgument (host not an IP address), Io (cannot bind).
  static Result<std::unique_ptr<InstructorServer>> Start(LearnedInstructor& instructor,
                                                         const InstructorServerOptions& options);
  ~InstructorServer();  // Stop()
  uint16_t port() const;
  int64_t requests() const;
  void Stop();

  struct Impl;

 private:
  explicit InstructorServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace demian::learned_instructor

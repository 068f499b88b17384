demian_fuzz(reply_fuzz backend/reply.cc serve/instructor_reply.cc common/status.cc)

demian_fuzz(reply_fuzz backend/reply.cc common/status.cc)

demian_fuzz(molmobot_fuzz dataset/molmobot_parse.cc common/status.cc)

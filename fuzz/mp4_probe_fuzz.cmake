demian_fuzz(mp4_probe_fuzz dataset/mp4_probe.cc common/status.cc)

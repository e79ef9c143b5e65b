# depth alone as one channel (GG-CNN); for networks trained from scratch
placement: only1

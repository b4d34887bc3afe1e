; EXPECT 2: G53 cannot be used in incremental mode
G91 G53 G0 Z0
M2

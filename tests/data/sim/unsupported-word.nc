; EXPECT 2: word 'D' is not supported
G0 X1 D5
M2

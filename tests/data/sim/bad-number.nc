; EXPECT 2: bad number after 'X'
G0 X1.2.3
M2

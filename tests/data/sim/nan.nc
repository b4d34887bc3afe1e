; EXPECT 2: bad number after 'X'
G0 XNAN
M2

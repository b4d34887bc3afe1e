; EXPECT 2: parameters and expressions
G0 X#1
M2

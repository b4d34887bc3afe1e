; EXPECT 2: comment with no closing
G0 X1 (oops
M2

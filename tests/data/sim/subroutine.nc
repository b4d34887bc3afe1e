; EXPECT 2: O-words
o100 sub
M2

; EXPECT 2: axis words with no motion mode
X10 Y10
M2

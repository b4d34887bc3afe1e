; EXPECT 2: greater than 199
M200
M2

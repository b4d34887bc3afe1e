; EXPECT 2: repeated X word
G0 X1 Y2 X3
M2

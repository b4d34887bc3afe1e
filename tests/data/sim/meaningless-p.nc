; EXPECT 2: P word with no G4, G64, G82 or arc to use it
G0 X1 P5
M2

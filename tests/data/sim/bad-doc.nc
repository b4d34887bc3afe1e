; EXPECT 3: max depth of cut: expected mm in 0.001..1000
(T5 mill D6.000 L100.000 F800 S12000 6mm flat end mill)
(T5 ASSEMBLY flute=18 shank=6 doc=-1.5)
M2

# k1, k2, b1, b2, b3 ~ |N(nominal, (scale·nominal)²)|, drawn once per run (the paper's "50%").
name: paper
enabled: true
spread: std   # std: s = scale·nominal | variance: s² = scale·nominal
scale: 0.5

# SimHash count-based bonus alpha / sqrt(n(phi(o, a))), k = 256 bits
name: count
alpha: 0.001

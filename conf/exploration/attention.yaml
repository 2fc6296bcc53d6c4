# ATTENTION: alpha * a_s(o, a) / sqrt(n) from the Transformer of Phase 1 (rounds as VACERL)
name: attention
alpha: 0.001

# CAI: alpha * KL of the goal-reaching probability under the taken action vs all actions
name: cai
alpha: 0.001

# VACERL: the causal intrinsic reward (Eq. 5-6) from the causal tree; settings in the causal group
name: vacerl

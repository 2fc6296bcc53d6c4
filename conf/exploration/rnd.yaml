# torchrl RNDTransform + RNDLoss; alpha scales the (normalised) prediction error
name: rnd
alpha: 0.001

tensorboard: false
wandb: false

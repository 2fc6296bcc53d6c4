tensorboard: true
wandb: false

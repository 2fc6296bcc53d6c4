tensorboard: false
wandb: true

# Training config of the shipped FMB arbiter, Hexagon demonstrations only
# (arch_dit.train.TrainConfig; paths relative to the repository root). The seed's
# hyper-parameters: DiT hidden 128, 4 blocks, 4 heads.
task: tasks/fmb.yaml
seed: 0
epochs: 150
batch_size: 32
lr: 0.0003
weight_decay: 0.0001
preset: seed
history: 4
head: classifier
mask: true
demos: 10
recovery_demos: true
only_successful: true
val_episodes: 2
refit_all: true
threads: 1

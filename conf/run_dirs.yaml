# @package _global_
# Run folders of DESIGN §6: outputs/<recipe>/<date>/<time>/ and multirun/<recipe>/<date>/<time>/<job>/.
hydra:
  run:
    dir: outputs/${hydra.job.name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${hydra.job.name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}

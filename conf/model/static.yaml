# @package _global_
# model=static: alias choosing conf/world_model/static.yaml (see train_world_model.yaml)

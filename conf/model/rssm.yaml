# @package _global_
# model=rssm: alias choosing conf/world_model/rssm.yaml (see train_world_model.yaml)

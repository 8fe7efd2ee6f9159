"""Dataset builder: environment bags (rosbag2 MCAP from ctramp-generate-dataset) -> npz shards.

Modules: bag_reader (one bag -> EnvRecord), augment (quarter-turn rotation, masking,
sub-trajectories), samples (map-completion triplets and CTrAMP pairs), shards (size-bounded,
resumable shard writer + manifest), build_dataset (``ctramp-build-dataset``).
Format: docs/dataset_format.md.
"""

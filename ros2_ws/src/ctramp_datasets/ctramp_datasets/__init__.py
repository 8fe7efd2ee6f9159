"""Headless dataset generation: seeded environments, robots driving waypoint routes, rosbag2 (MCAP) output.

Modules: bag_types (rosbags typestore with ctramp_msgs), bag_writer (numpy -> CDR -> MCAP),
episode (one environment in-process, no DDS), cli (``ctramp-generate-dataset``).
"""
# Recorded in every DONE file. 2 (2026-12-18): exact distances (ctramp_navigation.distance), so a seed
# gives the same bag on every run; bags of version 1 could differ between runs of one seed.
GENERATOR_VERSION = "ctramp-datagen-2"
# 3: randomised worlds and sensors (--randomize / --world-config): the bag also holds the episode's draw
# (/world/config and the metadata's custom data). Without randomisation a bag is a version-2 bag, byte
# for byte, and says so.
RANDOMIZED_GENERATOR_VERSION = "ctramp-datagen-3"


def generator_version(randomized: bool) -> str:
    """The version a bag is labelled with in its DONE file and in dataset manifests."""
    return RANDOMIZED_GENERATOR_VERSION if randomized else GENERATOR_VERSION

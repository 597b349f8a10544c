# The 10-scan KITTI sample beside the repository (../shared/data/kitti-mini).
dataset: kitti:../shared/data/kitti-mini
dataset_options: {}      # kitti accepts {sequences: ["00", "07"]}
splits: {map: ["00"], query: ["07"]}

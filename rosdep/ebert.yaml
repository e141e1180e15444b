# rosdep keys ebert_control needs that the public rosdistro does not define. On the robot:
#   echo "yaml file://$PWD/rosdep/ebert.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-ebert.list
#   rosdep update
# (every other key in package.xml is rosdistro's own)
python3-optuna-pip:
  debian:
    pip:
      packages: [optuna]
  ubuntu:
    pip:
      packages: [optuna]
python3-cmaes-pip:
  debian:
    pip:
      packages: [cmaes]
  ubuntu:
    pip:
      packages: [cmaes]
python3-pysoem-pip:
  debian:
    pip:
      packages: [pysoem]
  ubuntu:
    pip:
      packages: [pysoem]
python3-lz4:
  debian: [python3-lz4]
  ubuntu: [python3-lz4]
python3-backports-zstd-pip:
  debian:
    pip:
      packages: [backports.zstd]
  ubuntu:
    pip:
      packages: [backports.zstd]
python3-foxglove-sdk-pip:
  debian:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]

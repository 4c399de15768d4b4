# rosdep keys of the pip-only dependencies of rcdpr_ros (the QP solvers), for `rosdep install`.
# Register once on a Jazzy machine (from the workspace root):
#   echo "yaml file://$PWD/src/rcdpr_ros/rosdep/rcdpr_ros.yaml" | \
#     sudo tee /etc/ros/rosdep/sources.list.d/50-rcdpr_ros.list && rosdep update
# Where the upstream rosdistro already defines a key, its definition is the same pip package.
python3-qpsolvers-pip:
  debian:
    pip:
      packages: [qpsolvers]
  ubuntu:
    pip:
      packages: [qpsolvers]
python3-daqp-pip:
  debian:
    pip:
      packages: [daqp]
  ubuntu:
    pip:
      packages: [daqp]
python3-osqp-pip:
  debian:
    pip:
      packages: [osqp]
  ubuntu:
    pip:
      packages: [osqp]
python3-quadprog-pip:
  debian:
    pip:
      packages: [quadprog]
  ubuntu:
    pip:
      packages: [quadprog]

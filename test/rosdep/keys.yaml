# The rosdep keys of package.xml that are not ROS packages, with their Debian 12 packages, so that
# `make lint` can run catkin_lint with a rosdep database and no network: catkin_lint then reports
# any dependency key that is neither here nor a ROS package (a typo, a key nobody defines).
# The keys are those of the public rosdistro (rosdep/python.yaml); on a robot, `rosdep install`
# resolves them from there, not from this file.
python3-catkin-pkg:
  debian: [python3-catkin-pkg]
python3-setuptools:
  debian: [python3-setuptools]
python3-numpy:
  debian: [python3-numpy]
python3-opencv:
  debian: [python3-opencv]
python3-yaml:
  debian: [python3-yaml]
python3-tqdm:
  debian: [python3-tqdm]
python3-matplotlib:
  debian: [python3-matplotlib]
python3-skimage:
  debian: [python3-skimage]
python3-sklearn:
  debian: [python3-sklearn]
python3-pytest:
  debian: [python3-pytest]
python3-hypothesis:
  debian: [python3-hypothesis]
python3-pytorch-pip:
  debian:
    pip:
      packages: [torch]
python3-mujoco-pip:
  debian:
    pip:
      packages: [mujoco]

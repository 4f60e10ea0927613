# syntax=docker/dockerfile:1
# The CAN stack on the official ROS 2 Jazzy image (Ubuntu 24.04, Python 3.12): one image for
# every service of compose.yaml. ROS 2 comes from apt; the Python packages apt lacks come from
# PyPI at the versions pinned in requirements.txt; colcon builds the six can_* packages.
#   docker compose build          (or: docker build -t can-stack:jazzy .)
# Untested here: the development machines have no container engine (docs/compose.md).
FROM ros:jazzy

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp \
    MUJOCO_GL=egl

# python3-numpy: the apt ROS packages' message modules are compiled against Ubuntu's NumPy 1.x,
# so the image keeps it (a pip NumPy 2 would break them; see the constraint below).
# libegl1/libgl1/libosmesa6: MuJoCo's offscreen rendering (videos).
RUN apt-get update && apt-get install -y --no-install-recommends \
      python3-pip python3-venv python3-numpy python3-yaml \
      ros-jazzy-rmw-fastrtps-cpp \
      libegl1 libgl1 libosmesa6 \
    && rm -rf /var/lib/apt/lists/*

# A venv that sees apt's Python packages (rclpy's dependencies, numpy, colcon), so pip never
# touches the system site-packages (PEP 668). colcon runs as `python -m colcon` from it, so the
# installed console scripts start with this interpreter.
RUN python3 -m venv --system-site-packages /opt/can/venv
ENV VIRTUAL_ENV=/opt/can/venv PATH=/opt/can/venv/bin:$PATH

WORKDIR /ws
COPY requirements.txt /ws/requirements.txt
# Constraints: every pin of requirements.txt except the ROS wheels, colcon and torch (apt and the
# PyTorch index provide those) and numpy, which stays at apt's version.
RUN grep -vE '^(ros-|colcon|torch==|numpy==)' requirements.txt > /tmp/constraints.txt \
    && echo "numpy==$(python3 -c 'import numpy; print(numpy.__version__)')" >> /tmp/constraints.txt \
    && torch=$(grep -E '^torch==' requirements.txt) \
    && pip install -c /tmp/constraints.txt \
         --extra-index-url https://download.pytorch.org/whl/cpu "${torch}+cpu" \
    && pip install -c /tmp/constraints.txt \
         mujoco mcap mcap-ros2-support safetensors gymnasium matplotlib ImageIO \
         imageio-ffmpeg tqdm zstandard lz4 ray \
    && python -c 'import torch, mujoco, mcap, numpy; print("torch", torch.__version__, "numpy", numpy.__version__)'

COPY . /ws
RUN source /opt/ros/jazzy/setup.bash \
    && mkdir -p ros_ws bags runs \
    && cd ros_ws \
    && python -m colcon build --base-paths ../can_msgs ../can_ros ../can_sim ../can_bag \
         ../can_policy ../can_bringup \
         --event-handlers console_cohesion+ \
    && rm -rf build log

ENTRYPOINT ["/ws/deploy/entrypoint.sh"]
CMD ["bash"]

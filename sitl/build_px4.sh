#!/bin/bash
# Build PX4 SITL (SIH quadrotor) outside the project, per /work/shared/SITL.md.
# Sources are the bare snapshots the `fetch` tool brings into /work/.mirror:
#   UM-iRaL/PX4-Autopilot-2026, mavlink/mavlink, ArduPilot/pymavlink, mavlink/libevents,
#   PX4/PX4-GPSDrivers, PX4/heatshrink
# Result: /work/sitl/px4/build/px4_sitl_default/bin/px4
# Log: run as `bash /work/sitl/build_px4.sh > /work/sitl/px4_build.log 2>&1`
# Took 20 min on 2026-12-21 (clones and venv 3 min, `make` 17.6 min at -j2, nice 19, load 5-7)
set -ex
M=${MIRROR:-/work/.mirror}
S=${SITL_DIR:-/work/sitl}
JOBS=${JOBS:-2}
. "$(dirname "$0")/checkout.sh"   # co <mirror> <dest> <commit>
cd $S
if [ ! -d px4/.git ]; then
  # main of 2026-03; the snapshot leaves out files over 4 MB (docs assets and one CMSIS table
  # of gyro_fft, which is turned off below)
  co UM-iRaL+PX4-Autopilot-2026 px4 02e73e3b6f
fi
cd px4
pin() { git -C ${2:-.} ls-tree HEAD $1 | awk '{print $3}'; }
co mavlink+mavlink src/modules/mavlink/mavlink $(pin src/modules/mavlink/mavlink)
co ArduPilot+pymavlink src/modules/mavlink/mavlink/pymavlink \
  $(pin pymavlink src/modules/mavlink/mavlink)
co mavlink+libevents src/lib/events/libevents $(pin src/lib/events/libevents)
co PX4+PX4-GPSDrivers src/drivers/gps/devices $(pin src/drivers/gps/devices)
co PX4+heatshrink src/lib/heatshrink/heatshrink $(pin src/lib/heatshrink/heatshrink)
# modules whose sources or dependencies are not here
B=boards/px4/sitl/default.px4board
for k in MODULES_GYRO_FFT MODULES_UXRCE_DDS_CLIENT MODULES_SIMULATION_GZ_MSGS \
         MODULES_SIMULATION_GZ_BRIDGE MODULES_SIMULATION_GZ_PLUGINS; do
  sed -i "s/^CONFIG_$k=y/CONFIG_$k=n/" $B
done
grep -E 'GYRO_FFT|UXRCE|SIMULATION_GZ' $B
if [ ! -x $S/px4venv/bin/python ]; then
  python3 -m venv $S/px4venv
  $S/px4venv/bin/pip install -q empy==3.3.4 pyros-genmsg jinja2 pyyaml jsonschema future \
    kconfiglib packaging numpy toml pymavlink lark pyserial psutil cerberus pygments
fi
export PATH=$S/px4venv/bin:$PATH
# the submodules are plain clones: PX4's cmake must not try to update them
export GIT_SUBMODULES_ARE_EVIL=1
export CMAKE_BUILD_PARALLEL_LEVEL=$JOBS
# j= is what PX4's Makefile passes to ninja (it reads -j from `ps T`, absent without a tty)
time nice -n 19 make px4_sitl_default j=$JOBS
ls -la build/px4_sitl_default/bin/px4

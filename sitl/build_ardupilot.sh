#!/bin/bash
# Build ArduCopter SITL outside the project, per /work/shared/SITL.md
set -ex
M=${MIRROR:-/work/.mirror}
S=${SITL_DIR:-/work/sitl}
. "$(dirname "$0")/checkout.sh"   # co <mirror> <dest> <commit>
cd $S
if [ ! -d ardupilot/.git ]; then
  co blitzy-public-samples+ardupilot-blitzy ardupilot 2598e9d4b2
fi
cd ardupilot
pin() { git -C ${2:-.} ls-tree HEAD $1 | awk '{print $3}'; }
co ArduPilot+waf modules/waf $(pin modules/waf)
co ArduPilot+mavlink modules/mavlink $(pin modules/mavlink)
co ArduPilot+pymavlink modules/mavlink/pymavlink $(pin pymavlink modules/mavlink)
co dronecan+DSDL modules/DroneCAN/DSDL $(pin modules/DroneCAN/DSDL)
co dronecan+libcanard modules/DroneCAN/libcanard $(pin modules/DroneCAN/libcanard)
co dronecan+dronecan_dsdlc modules/DroneCAN/dronecan_dsdlc $(pin modules/DroneCAN/dronecan_dsdlc)
co littlefs-project+littlefs modules/littlefs $(pin modules/littlefs)
co ArduPilot+lwip modules/lwip HEAD
# gcc 12: unused variable in littlefs
grep -q "Wno-unused-variable" Tools/ardupilotwaf/littlefs.py || \
  sed -i "s/'-Wno-shadow'/'-Wno-shadow', '-Wno-unused-variable'/" Tools/ardupilotwaf/littlefs.py
grep -n "Wno-unused-variable" Tools/ardupilotwaf/littlefs.py
if [ ! -x $S/venv/bin/python ]; then
  python3 -m venv $S/venv
  $S/venv/bin/pip install -q empy==3.3.4 pexpect future pymavlink dronecan
fi
export PATH=$S/venv/bin:$PATH
nice -n 19 ./waf configure --board sitl --no-submodule-update
nice -n 19 ./waf copter -j2
ls -la build/sitl/bin/arducopter

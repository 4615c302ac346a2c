# The README's two commands are `make demo` and `make test`; both set the workspace up first.
SHELL := /bin/bash
PYTHON ?=
ARGS ?=
ARDUCOPTER ?=
PX4 ?=

.PHONY: help setup test demo lint clean sitl-test

help:
	@echo 'make setup   create .venv, install requirements.txt, colcon build src/ into install/'
	@echo 'make test    run the whole test suite (sets up first when needed)'
	@echo 'make demo    run the end-to-end job (sets up first when needed)'
	@echo 'make lint    flake8 over src/ and test/'
	@echo 'make sitl-test ARDUCOPTER=/path/to/arducopter PX4=/path/to/px4'
	@echo '             opt-in: formation fly on autopilot SITL, either or both (see ../shared/SITL.md)'
	@echo 'make clean   remove build/, install/, log/ (keeps .venv)'

setup:
	@PYTHON=$(PYTHON) tools/setup.sh

test: setup
	@tools/with_env python -m pytest $(ARGS)

demo: setup
	@tools/with_env tools/demo.sh $(ARGS)

lint: setup
	@tools/with_env python -m flake8 src test bench tools sitl

# opt-in, not part of `make test` (pytest.ini's testpaths leave sitl/ out); skipped without
# the binaries; building them: ../shared/SITL.md
sitl-test: setup
	@ARDUCOPTER=$(if $(ARDUCOPTER),$(abspath $(ARDUCOPTER))) PX4=$(if $(PX4),$(abspath $(PX4))) \
		tools/with_env python -m pytest sitl -s -p no:cacheprovider $(ARGS)

clean:
	rm -rf build install log

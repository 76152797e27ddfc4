# The two commands of the README: `make run` (the main job) and `make test` (the tests).
# Both set up what a fresh machine lacks first (scripts/setup.sh, idempotent).
VENV := .venv/bin
CPP_BUILD := build/cpp

.PHONY: setup run test test-cpp check-wheel bench bench-cycle bench-faults clean

setup:
	bash scripts/setup.sh

run: setup
	$(VENV)/holdsite run --out results/run

test-cpp: setup
	cmake -S . -B $(CPP_BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release -DHOLDSITE_BUILD_TESTS=ON \
	  -DPython_EXECUTABLE=$(CURDIR)/$(VENV)/python >/dev/null
	cmake --build $(CPP_BUILD) -j2
	ctest --test-dir $(CPP_BUILD) --output-on-failure

test: test-cpp
	$(VENV)/python -m pytest -q -n 2 --dist loadgroup

# The sdist and wheel from a clean clone of HEAD, the wheel run in a fresh venv (CI runs it).
check-wheel:
	bash scripts/check_wheel.sh

bench: setup
	$(VENV)/python bench/bench_vision.py
	$(VENV)/python bench/bench_sim.py

bench-cycle: setup
	$(VENV)/python bench/bench_cycle.py --loads 10 --parts connecting_rod:20

bench-faults: setup
	$(VENV)/python bench/bench_faults.py

clean:
	rm -rf build .venv results

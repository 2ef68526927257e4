# tsidedu: every target creates .venv on first use and reuses it afterwards
# (reinstalling only when environment.txt or pyproject.toml changed).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO   ?= 2r-computed-torque

.PHONY: demo test test-fast lint bench-grading lab release grade validate samples bench clean

$(STAMP): environment.txt pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q pip==26.3
	$(PY) -m pip install -q -r environment.txt
	$(PY) -m pip install -q --no-deps --no-build-isolation -e .
	touch $@

demo: $(STAMP)          ## run a lecture demo (headless-safe); DEMO=name picks another
	$(PY) -m tsidedu demo $(DEMO)

TEST_WORKERS ?= auto
test: $(STAMP)          ## lint, then the whole test suite on every core (the command CI runs)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile --durations=25

test-fast: $(STAMP)     ## the library tests only (no notebooks, grading runs or browser): about 1 min on 2 cores
	$(PY) -m pytest -q -n $(TEST_WORKERS) -m "not slow and not browser" -p no:cacheprovider

lint: $(STAMP)          ## ruff on the package, tests, benchmarks and solution notebooks
	$(VENV)/bin/ruff check .

lab: $(STAMP)           ## JupyterLab on 127.0.0.1 as the instructor's home (as root: as user tsidedu-instructor)
	$(PY) -m tsidedu.instructor.lab $(if $(LAB_PORT),--port=$(LAB_PORT))

release: $(STAMP)       ## generate lectures/ (student release) from solutions/; LECTURE=NN_name for one
	$(PY) -m tsidedu release $(LECTURE)

grade: $(STAMP)         ## autograde course/submitted in the sandbox; LECTURE=NN_name STUDENT=id to narrow
	$(PY) -m tsidedu grade $(LECTURE) $(addprefix --student ,$(STUDENT))

validate: $(STAMP)      ## solutions pass every test, the release fails every graded test; LECTURE=NN_name
	$(PY) -m tsidedu validate $(LECTURE)

samples: $(STAMP)       ## write the sample class into course/submitted (generated, git-ignored)
	$(PY) -m tsidedu samples

.PHONY: student
student: $(STAMP)       ## the student edition: build/tsidedu-student/ and build/tsidedu-student.zip
	$(PY) -m tsidedu student --out build

.PHONY: book
book: $(STAMP)          ## the course website in build/book/ (Sphinx + myst-nb; lectures executed, cached in build/book-cache)
	$(PY) -m tsidedu.instructor.book

bench: $(STAMP)         ## benchmark ratios (control step vs bare pinocchio, QP vs quadprog)
	$(PY) benchmarks/run.py

bench-grading: $(STAMP) ## grading at class size: serial vs 2 workers, parent CPU per submission, a cluster projection (slow)
	$(PY) benchmarks/grading.py

.PHONY: similarity report export draws bench-similarity
similarity: $(STAMP)    ## answers compared across the class and with the package: table, course/similarity.html; LECTURE=NN_name
	$(PY) -m tsidedu similarity $(LECTURE)

report: $(STAMP)        ## per exercise: mean, full/partial/zero, discrimination, failures; course/report.html; LECTURE=NN_name
	$(PY) -m tsidedu report $(LECTURE)

FORMAT ?= canvas
export: $(STAMP)        ## the gradebook as the LMS imports it: FORMAT=canvas|moodle|csv MAP=ids.csv -> course/grades-FORMAT.csv
	$(PY) -m tsidedu export --format $(FORMAT) $(if $(MAP),--map $(MAP))

DRAWS ?= 20
draws: $(STAMP)         ## each solution's test cells over DRAWS fresh draws (SEED=S: reproducible); LECTURE=NN_name
	$(PY) -m tsidedu validate --draws $(DRAWS) $(if $(SEED),--seed $(SEED)) $(LECTURE)

bench-similarity: $(STAMP) ## similarity on a planted class: recall, honest pairs flagged, time for 300 students
	$(PY) benchmarks/similarity.py

clean:
	rm -rf build course/autograded course/feedback course/gradebook.db course/grades.csv \
	    course/similarity.html course/report.html course/grades-*.csv

from coordplan.cli import run

run()

from softhand.cli import run

run()

from pp_r2r.cli import cli

cli(prog_name="pp-r2r")

from mefx.cli import main

main()

"""`python -m pipeline`: the same as the `pipeline` command."""

if __name__ == "__main__":
    from pipeline.cli import main

    main()

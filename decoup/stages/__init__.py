"""Pipeline stages. Each module has one public `run(cfg)`: it reads upstream artifacts through the artifact store
and writes its own. A stage never reaches into another stage's internals."""

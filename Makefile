# The two front-door commands: `make run` (the console on the simulated rig)
# and `make test` (the whole test suite). Both install what is missing first.
.PHONY: setup run test bench bench-build lint install

setup:
	./scripts/setup.sh

# Both binaries: the console and its capture helper (video files, webcams).
run: setup
	cargo build --release --locked --bins
	$(TARGET_DIR)/release/ballstriker

# Every test in its own process under cargo-nextest (.config/nextest.toml:
# no retries, a timeout for a hang, the wall-clock rigs one at a time).
test: setup
	cargo nextest run --locked --workspace --no-fail-fast
	./crates/rigproto/check-no-std.sh

# The benches built (not run) with the tests' profile, so they reuse its
# artifacts; `make bench` runs them.
bench-build:
	cargo build --locked --benches --profile test

bench:
	cargo bench --locked

lint:
	cargo fmt --check
	cargo clippy --locked --all-targets -- -D warnings

# `make install PREFIX=DIR` (default /usr/local): the binary and its capture
# helper (ballstriker-capture, which reads video files and webcams) in DIR/bin, the
# man page in DIR/share/man/man1 and the bash, zsh and fish completions
# where each shell looks under DIR/share, all from the CLI's own definition.
# Each file is written beside its place and renamed into it.
# INSTALL_PROFILE=test installs the tests' build instead of a release build.
PREFIX ?= /usr/local
INSTALL_PROFILE ?= release
TARGET_DIR := $(or $(CARGO_TARGET_DIR),target)
PROFILE_DIR := $(if $(filter dev test,$(INSTALL_PROFILE)),debug,$(INSTALL_PROFILE))
BIN := $(TARGET_DIR)/$(PROFILE_DIR)/ballstriker
DEST := $(DESTDIR)$(PREFIX)

install: setup
	cargo build --locked --profile $(INSTALL_PROFILE) --bin ballstriker --bin ballstriker-capture
	install -d $(DEST)/bin $(DEST)/share/man/man1 $(DEST)/share/bash-completion/completions \
		$(DEST)/share/zsh/site-functions $(DEST)/share/fish/vendor_completions.d
	install -m 755 $(BIN) $(DEST)/bin/ballstriker
	install -m 755 $(BIN)-capture $(DEST)/bin/ballstriker-capture
	$(BIN) man > $(DEST)/share/man/man1/ballstriker.1.tmp && mv $(DEST)/share/man/man1/ballstriker.1.tmp $(DEST)/share/man/man1/ballstriker.1
	$(BIN) completions bash > $(DEST)/share/bash-completion/completions/ballstriker.tmp && mv $(DEST)/share/bash-completion/completions/ballstriker.tmp $(DEST)/share/bash-completion/completions/ballstriker
	$(BIN) completions zsh > $(DEST)/share/zsh/site-functions/_ballstriker.tmp && mv $(DEST)/share/zsh/site-functions/_ballstriker.tmp $(DEST)/share/zsh/site-functions/_ballstriker
	$(BIN) completions fish > $(DEST)/share/fish/vendor_completions.d/ballstriker.fish.tmp && mv $(DEST)/share/fish/vendor_completions.d/ballstriker.fish.tmp $(DEST)/share/fish/vendor_completions.d/ballstriker.fish

#!/bin/sh
# Install fusewatch as a service: the venv under /opt/fusewatch, configuration under
# /etc/fusewatch, recordings and calibration under /var/lib/fusewatch, the systemd unit and the
# udev rules. Run from a clone:   sudo deploy/install.sh
# --root DIR installs into DIR instead of / (a throwaway root, an image being built): nothing
# is then asked of systemd, udev or the user database (and the venv's own paths name DIR).
# --extras oak,mlx90640 installs those extras too (the README's sensor table names each).
set -eu
ROOT=""
PYTHON=python3
EXTRAS=""
while [ $# -gt 0 ]; do
    case "$1" in
        --root) ROOT="${2:?--root needs a directory}"; shift 2 ;;
        --python) PYTHON="${2:?--python needs an interpreter}"; shift 2 ;;
        --extras) EXTRAS="[${2:?--extras needs a list, e.g. oak,mlx90640}]"; shift 2 ;;
        -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
        *) echo "install.sh: unknown argument $1 (use --root DIR, --python PY, --extras A,B)" >&2; exit 2 ;;
    esac
done
SRC=$(cd "$(dirname "$0")/.." && pwd)
OPT="$ROOT/opt/fusewatch"; ETC="$ROOT/etc/fusewatch"; VAR="$ROOT/var/lib/fusewatch"

install -d "$OPT" "$ETC" "$VAR/recordings" "$ROOT/etc/systemd/system" "$ROOT/etc/udev/rules.d"
"$PYTHON" -m venv "$OPT/.venv"
"$OPT/.venv/bin/pip" install --quiet --upgrade pip
# from a clean copy: a build/ left in the clone could carry modules it no longer has
COPY=$(mktemp -d)
trap 'rm -rf "$COPY"' EXIT
tar -C "$SRC" --exclude=./.venv --exclude=./.git --exclude=./build -cf - . | tar -C "$COPY" -xf -
"$OPT/.venv/bin/pip" install --quiet "$COPY$EXTRAS"
# an existing configuration is the operator's: never overwritten
[ -e "$ETC/fusewatch.toml" ] || install -m 0644 "$SRC/deploy/fusewatch.toml" "$ETC/fusewatch.toml"
install -m 0644 "$SRC/deploy/fusewatch.service" "$ROOT/etc/systemd/system/fusewatch.service"
# the fleet's server, for the machine beside the fleet's router (not enabled: README, "The fleet's view")
[ -e "$ETC/fleet.toml" ] || install -m 0644 "$SRC/deploy/fleet.toml" "$ETC/fleet.toml"
install -m 0644 "$SRC/deploy/fusewatch-fleet.service" "$ROOT/etc/systemd/system/fusewatch-fleet.service"
install -m 0644 "$SRC/deploy/99-fusewatch.rules" "$ROOT/etc/udev/rules.d/99-fusewatch.rules"

if [ -z "$ROOT" ]; then
    id fusewatch >/dev/null 2>&1 || useradd --system --home-dir "$VAR" --groups video,dialout,plugdev fusewatch
    # an MLX90640 on the header: /dev/i2c-N is group i2c where the OS has one (Raspberry Pi OS, JetPack)
    if getent group i2c >/dev/null; then usermod -aG i2c fusewatch; fi
    chown -R fusewatch: "$VAR"
    udevadm control --reload || true
    systemctl daemon-reload
    echo "installed. Edit /etc/fusewatch/fusewatch.toml, check it with"
    echo "  $OPT/.venv/bin/fusewatch doctor --config /etc/fusewatch/fusewatch.toml"
    echo "then: sudo systemctl enable --now fusewatch"
else
    echo "installed into $ROOT"
fi

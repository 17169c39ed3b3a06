#!/bin/sh
# make arm64-check (as root; not in CI: tens of minutes): an arm64 Debian bookworm root built with
# Debian's debootstrap, run under Debian's qemu-user-static, the project installed into it the way
# deploy/install.sh does on a Pi, then `fusewatch doctor` and 30 s of `fusewatch run` on the
# simulated scene with a recorder counting the people messages that come out. Prints one JSON
# line (and writes it to docs/report/arm64.json for REPORT.md). The root is kept for the next run
# (ARM64_ROOT, default /var/tmp/fusewatch-arm64): a second run skips debootstrap.
set -eu
cd "$(dirname "$0")/.."
SRC=$(pwd)
ROOTFS=${ARM64_ROOT:-/var/tmp/fusewatch-arm64}
RUN_S=${ARM64_RUN_S:-30}
T0=$(date +%s)
MISSING=""
command -v debootstrap >/dev/null 2>&1 || MISSING="$MISSING debootstrap"
[ -e /usr/bin/qemu-aarch64-static ] || MISSING="$MISSING qemu-user-static binfmt-support"
if [ -n "$MISSING" ]; then
    apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $MISSING >/dev/null
fi
# the kernel runs arm64 binaries through qemu once binfmt_misc knows them
[ -e /proc/sys/fs/binfmt_misc/register ] || mount -t binfmt_misc binfmt_misc /proc/sys/fs/binfmt_misc
[ -e /proc/sys/fs/binfmt_misc/qemu-aarch64 ] || update-binfmts --enable qemu-aarch64
T1=$(date +%s)
if [ ! -x "$ROOTFS/usr/bin/python3" ]; then
    rm -rf "$ROOTFS"
    debootstrap --arch=arm64 --variant=minbase --include=python3,python3-venv,ca-certificates,procps \
        bookworm "$ROOTFS" http://deb.debian.org/debian >"$ROOTFS.debootstrap.log" 2>&1
fi
T2=$(date +%s)
# this machine's CA bundle (its registries' proxy), the clone's committed tree, /proc and /dev
cp /etc/ssl/certs/ca-certificates.crt "$ROOTFS/etc/ssl/certs/ca-certificates.crt"
rm -rf "$ROOTFS/src/fusewatch" "$ROOTFS/opt/fusewatch" && mkdir -p "$ROOTFS/src/fusewatch"
git -C "$SRC" archive HEAD | tar -C "$ROOTFS/src/fusewatch" -xf -
mountpoint -q "$ROOTFS/proc" || mount -t proc proc "$ROOTFS/proc"
mountpoint -q "$ROOTFS/dev" || mount --bind /dev "$ROOTFS/dev"
trap 'umount "$ROOTFS/proc" "$ROOTFS/dev" 2>/dev/null || true' EXIT
IN="env -i PATH=/usr/bin:/bin HOME=/root SSL_CERT_FILE=/etc/ssl/certs/ca-certificates.crt /usr/sbin/chroot $ROOTFS"
$IN sh -c 'cd /src/fusewatch && deploy/install.sh --root /' >"$ROOTFS.install.log" 2>&1
T3=$(date +%s)
FW=/opt/fusewatch/.venv/bin/fusewatch
$IN $FW doctor >"$ROOTFS.doctor.log" 2>&1 && DOCTOR=0 || DOCTOR=$?
T4=$(date +%s)
$IN sh -c "$FW run --listen tcp/127.0.0.1:7601 >/tmp/run.log 2>&1 & echo \$! >/tmp/run.pid"
$IN $FW record --connect tcp/127.0.0.1:7601 --out /tmp/people.mcap --duration "$RUN_S" --quiet people \
    >"$ROOTFS.record.log" 2>&1 || true
$IN sh -c 'kill -TERM $(cat /tmp/run.pid); for i in $(seq 50); do kill -0 $(cat /tmp/run.pid) 2>/dev/null || exit 0; sleep 0.2; done'
PEOPLE=$($IN /opt/fusewatch/.venv/bin/python -c "
from service.recording import read_recording
print(sum(1 for r in read_recording('/tmp/people.mcap') if r.key.endswith('/people')))" 2>/dev/null || echo 0)
T5=$(date +%s)
PY=$($IN /usr/bin/python3 -c 'import platform; print(platform.python_version(), platform.machine())')
LINE="{\"arch\": \"${PY#* }\", \"python\": \"${PY% *}\", \"doctor_exit\": $DOCTOR, \"people_messages\": $PEOPLE,"
LINE="$LINE \"run_s\": $RUN_S, \"tools_s\": $((T1 - T0)), \"debootstrap_s\": $((T2 - T1)), \"install_s\": $((T3 - T2)),"
LINE="$LINE \"doctor_s\": $((T4 - T3)), \"run_and_count_s\": $((T5 - T4)), \"total_s\": $((T5 - T0))}"
echo "$LINE" | tee docs/report/arm64.json
[ "$PEOPLE" -gt 0 ] && [ "$DOCTOR" -eq 0 ]

# Turns a golden rig.toml (every source read from a `replay` recording, as `starfix solve`
# wants it) into the live configuration starfixd runs with in the VM:
#  - each CAN source's (a CAN protocol, or any whose recording is a candump log)
#    `replay = "X.log"` becomes `can = "vcan0"` — all on one bus, as on a rig (with
#    separate_buses=1: `can = "vcanK"`, one interface per distinct recording) — and its
#    `pace`/`replay_format` go;
#  - sources on other transports are kept (their recordings replayed by the service);
#  - relative paths that exist beside the rig file are made absolute under the guest's
#    /repo mount, since the live config lives elsewhere;
#  - `[publish]` is replaced by stdout + a file log in /out + TCP on loopback.
# With livedir set, the same rig instead reads what vcanK carried in the VM, from
# LIVEDIR/live-vcanK.log (for `starfix solve` of the frames as received), keeping [publish].
# Variables: casedir (host dir of the rig file), guestdir (the same dir in the guest),
#   outdir (guest dir for the service's output), map (file to write "vcanK log" lines to),
#   can_protocols (space-separated protocol keys on CAN), noncan (optional: file to list
#   the sources that are not on CAN in, "protocol recording" per line).
# Only the flat `key = value` lines this project's configs use are understood.

function flush_source(   i, line, iface, n) {
	if (!in_source) return
	if (replay != "" && (is_can[proto] || is_candump(replay))) {
		if (!(replay in iface_of)) {
			# One bus, as on a rig (every CAN source on vcan0, each decoder seeing the
			# others' frames), unless separate_buses is set: one vcanK per recording.
			iface_of[replay] = separate_buses ? "vcan" nifaces++ : "vcan0"
			print iface_of[replay], replay > map
		}
		iface = iface_of[replay]
	}
	if (iface == "" && noncan != "") print proto, replay > noncan
	for (i = 1; i <= nlines; i++) {
		line = lines[i]
		if (iface != "" && line ~ /^[ \t]*replay[ \t]*=/) {
			if (livedir != "") print "replay = \"" livedir "/live-" iface ".log\""
			else print "can = \"" iface "\""
			continue
		}
		if (iface != "" && livedir == "" && line ~ /^[ \t]*(pace|replay_format)[ \t]*=/) continue
		print absolutise(line)
	}
	in_source = 0; nlines = 0; proto = ""; replay = ""
}

# `key = "relative/path"` → `key = "GUESTDIR/relative/path"` when the path exists.
function absolutise(line,   v, pre) {
	if (match(line, /^[ \t]*[A-Za-z0-9_-]+[ \t]*=[ \t]*"[^"\/][^"]*"/)) {
		v = line
		sub(/^[^"]*"/, "", v)
		sub(/".*$/, "", v)
		if (system("test -e \"" casedir "/" v "\"") == 0) {
			pre = line
			sub(/".*$/, "", pre)
			return pre "\"" guestdir "/" v "\"" substr(line, index(line, "\"" v "\"") + length(v) + 2)
		}
	}
	return line
}

# Whether a recording is a candump -l log (its first frame line), whatever the protocol
# key: the native tracker frame runs on serial and on CAN under one key.
function is_candump(f) {
	return system("grep -m1 -v '^#' \"" casedir "/" f "\" 2>/dev/null | grep -qE '^\\([0-9]+\\.[0-9]+\\) +[^ ]+ +[0-9A-Fa-f]+#'") == 0
}

function value_of(line,   v) {
	v = line
	sub(/^[^=]*=[ \t]*"/, "", v)
	sub(/".*$/, "", v)
	return v
}

BEGIN {
	n = split(can_protocols, p, " ")
	for (i = 1; i <= n; i++) is_can[p[i]] = 1
	nifaces = 0
}

/^[ \t]*\[/ {
	flush_source()
	skipping = 0
	if ($0 ~ /^[ \t]*\[\[source\]\]/) { in_source = 1; nlines = 1; lines[1] = $0; next }
	if ($0 ~ /^[ \t]*\[publish\]/ && livedir == "") { skipping = 1; next }
	print; next
}

skipping { next }

in_source {
	lines[++nlines] = $0
	if ($0 ~ /^[ \t]*protocol[ \t]*=/) proto = value_of($0)
	if ($0 ~ /^[ \t]*replay[ \t]*=/) replay = value_of($0)
	next
}

{ print absolutise($0) }

END {
	flush_source()
	if (livedir != "") exit
	print ""
	print "[publish]"
	print "stdout = true"
	print "file = \"" outdir "/fix.ndjson\""
	print "tcp = \"127.0.0.1:2949\""
}

# Live FIX objects ($b) against the offline solve of the same recordings ($a), pairwise in
# order (jq -n -r --slurpfile a OFFLINE --slurpfile b LIVE -f compare.jq). The live receive
# times equal the recorded ones only to within the guest's clock sync and the replay's
# jitter (a few to a few hundred ms under emulation), which can move a sample across a
# window edge: so the same windows (seq, frame counts) and positions and azimuths within
# `tol` of the published 1σ, rather than identical digits. Prints one line per fix, then a
# summary; the last line is "ok" or "FAIL".
def tol: 0.05;
def rad: . * 3.141592653589793 / 180;
def secs: (split(".") as $p | ($p[0] + "Z" | fromdateiso8601) + ("0." + ($p[1] // "0Z" | rtrimstr("Z")) | tonumber));
def wrap180: if . > 180 then . - 360 elif . < -180 then . + 360 else . end;
def abs: if . < 0 then -. else . end;

($a | length) as $na | ($b | length) as $nb
| [range(0; [$na, $nb] | min) as $i | $a[$i] as $o | $b[$i] as $l
   | {seq: $l.seq,
      same: ($l.seq == $o.seq and $l.frames == $o.frames and $l.rejected == $o.rejected),
      frames: "\($o.frames)/\($l.frames)",
      dt_ms: ((($l.time | secs) - ($o.time | secs)) * 1000),
      dn_m: (($l.lat - $o.lat) | rad * 6371000),
      de_m: (($l.lon - $o.lon) | rad * 6371000 * ($o.lat | rad | cos)),
      daz_arcsec: (($l.azimuth - $o.azimuth) | wrap180 * 3600)}
   | .rn = (.dn_m / $o.sigma_n_m) | .re = (.de_m / $o.sigma_e_m)
   | .raz = (.daz_arcsec / $o.sigma_azimuth_arcsec)] as $d
| ($d[] | "seq \(.seq): frames offline/live \(.frames), time \(.dt_ms * 1000 | round / 1000) ms, north \(.dn_m * 1000 | round / 1000) m (\(.rn * 10000 | round / 10000) σ), east \(.de_m * 1000 | round / 1000) m (\(.re * 10000 | round / 10000) σ), azimuth \(.daz_arcsec * 1000 | round / 1000)\" (\(.raz * 10000 | round / 10000) σ)"),
  ([$d[] | [(.rn | abs), (.re | abs), (.raz | abs)] | max] | max // 0) as $worst
| "largest difference \($worst * 10000 | round / 10000) σ (tolerance \(tol) σ), \($na) offline / \($nb) live fixes",
  (if $na == $nb and $na > 0 and ([$d[] | .same] | all) and $worst <= tol then "ok" else "FAIL" end)

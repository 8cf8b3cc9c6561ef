# §3.3: every module evolved separately.
kind: nonmodular

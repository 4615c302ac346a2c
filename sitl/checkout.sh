# Sourced by the SITL build scripts: the mirror (M) checkout shared by both.
# co <mirror> <dest> <commit>: clone and check out, skipping blobs the snapshot left out
co() {
  local r=$1 d=$2 c=$3
  rm -rf $d
  git clone -q --no-checkout $M/$r/repo $d
  ( cd $d
    git ls-tree -r $c | awk '$2=="blob"{print $3" "$4}' > .git/blobs.txt
    cut -d' ' -f1 .git/blobs.txt | git cat-file --batch-check | awk '/missing/{print $1}' > .git/missing.txt
    git config core.sparseCheckout true
    { echo '/*'; grep -F -f .git/missing.txt .git/blobs.txt | cut -d' ' -f2- | sed 's|^|!/|'; } > .git/info/sparse-checkout
    echo "$d: $(wc -l < .git/missing.txt) blobs missing"
    git checkout -q -f $c
    git log --oneline -1 )
}

// PDMS sample of theory.md section 1 for geometry.type = "gmsh": a cylinder (radius Rc,
// height H) topped by a spherical cap (radius of curvature R, height h), summit at the
// origin, body in z <= 0; half model y >= 0 when half = 1.  With Ry > 0 the cap is that of an
// ellipsoid whose radii of curvature at the summit are R (x-z plane) and Ry (y-z plane):
// semi-axes R (x), sqrt(R Ry) (y), R (z); its base is an ellipse.
// Structured all-hex mesh (transfinite blocks, no tetrahedra): a column |x|, |y| <= b under
// the summit with a grid of lc_contact in x and y on the cap (the contact region), three (four for
// the full model) blocks from the column to the cap base circle rho = a and as many from there
// to the lateral surface, split along the diagonals from the column corners.  Cell sizes grow
// by the factor "growth" away from the column (radially) and from the top (in depth); the
// lateral surface has cells of about lc.  Every DefineConstant can be set from the scene:
// [geometry] parameters = {lc_contact = 0.3e-3}.
SetFactory("OpenCASCADE");
Geometry.OCCBoundsUseStl = 1;  // tight bounding boxes of the cap faces (for Surface In BoundingBox)
DefineConstant[
  R = {9.42e-3, Name "R"}, h = {2e-3, Name "h"}, Rc = {15e-3, Name "Rc"}, H = {6e-3, Name "H"},
  lc = {3e-3, Name "lc"}, lc_contact = {0.3e-3, Name "lc_contact"},
  b = {1.5e-3, Name "b"}, growth = {1.25, Name "growth"}, half = {1, Name "half"},
  Ry = {0, Name "Ry"}
];
sy = Ry > 0 ? Sqrt(Ry / R) : 1;   // y-scale of the ellipsoid (1: the sphere)
a = Sqrt(2 * R * h - h * h);   // cap base radius (its semi-axis along x; a sy along y)
Ht = H + h;
e = 1e-7;
N = 2 * Ceil(b / lc_contact - 1e-9);     // cells along x across the column (b = N lc_contact / 2)
b = N * lc_contact / 2;
Cylinder(1) = {0, 0, -Ht, 0, 0, H, Rc};
Rotate {{0, 0, 1}, {0, 0, 0}, Pi / 4} { Volume{1}; }  // the cylinder seam onto a diagonal
Sphere(2) = {0, 0, -R, R};
Rotate {{1, 0, 0}, {0, 0, -R}, Pi / 2} { Volume{2}; }  // poles and seam of its parametrisation at z = -R
Cylinder(3) = {0, 0, -h, 0, 0, 2 * h, Rc};  // above the summit: no tangent point there
BooleanIntersection(4) = { Volume{2}; Delete; }{ Volume{3}; Delete; };
BooleanUnion(5) = { Volume{1}; Delete; }{ Volume{4}; Delete; };
body = 5;
If (half)
  Box(10) = {-2 * Rc, 0, -2 * Ht, 4 * Rc, 2 * Rc, 4 * Ht};
  BooleanIntersection(11) = { Volume{body}; Delete; }{ Volume{10}; Delete; };
  body = 11;
EndIf
// the pieces: column, core rho < a, diagonal cuts from the column corners outwards
// the column is cut into one vertical box per cell, so that the cap nodes of the column sit
// at exactly x = i lc_contact, y = j lc_contact (on the sphere), like those of the built-in cap
cells() = {};
For i In {0 : N - 1}
  For j In {(half ? N / 2 : 0) : N - 1}
    t = newv;
    Box(t) = {-b + i * lc_contact, -b + j * lc_contact, -Ht - 1e-3, lc_contact, lc_contact, Ht + 2e-3};
    cells() += t;
  EndFor
EndFor
col() = BooleanIntersection{ Volume{cells()}; Delete; }{ Volume{body}; };
t = newv;
Cylinder(t) = {0, 0, -Ht - 1e-3, 0, 0, Ht + 2e-3, a};
Rotate {{0, 0, 1}, {0, 0, 0}, Pi / 4} { Volume{t}; }
core() = BooleanIntersection{ Volume{t}; Delete; }{ Volume{body}; };
diag() = {};
corners() = {1, 3};
If (!half)
  corners() += {5, 7};
EndIf
For k In {0 : #corners() - 1}
  th = corners(k) * Pi / 4;
  t = news;
  Rectangle(t) = {0, -Ht - 1e-3, 0, 2 * Rc, Ht + 2e-3};
  Rotate {{1, 0, 0}, {0, 0, 0}, Pi / 2} { Surface{t}; }
  Rotate {{0, 0, 1}, {0, 0, 0}, th} { Surface{t}; }
  Translate {b * Sqrt(2) * Cos(th), b * Sqrt(2) * Sin(th), 0} { Surface{t}; }
  d() = BooleanIntersection{ Surface{t}; Delete; }{ Volume{body}; };
  diag() += d();
EndFor
// rays: from every node of the column sides, as on the built-in cap, a straight vertical cut to
// the cap base circle at the equal-angle position, and from there a radial cut to Rc
rays() = {};
For side In {0 : 3}
  For m In {1 : N - 1}
    tq = -1 + 2 * m / N;                    // position along the side, -1 .. 1
    th = side * Pi / 2 + tq * Pi / 4;
    px = b * (side == 0 ? 1 : side == 2 ? -1 : (side == 1 ? -tq : tq));
    py = b * (side == 1 ? 1 : side == 3 ? -1 : (side == 0 ? tq : -tq));
    If (!half || py > e)   // the half model: none on y = 0 (its boundary) nor below
      For seg In {0 : 1}
        // inner: from the column side to beyond a; outer: radial from inside a to beyond Rc
        ra = a;
        x0 = seg ? 0.5 * ra * Cos(th) : px;    y0 = seg ? 0.5 * ra * Sin(th) : py;
        x1 = seg ? 2 * Rc * Cos(th) : px + 1.5 * (ra * Cos(th) - px);
        y1 = seg ? 2 * Rc * Sin(th) : py + 1.5 * (ra * Sin(th) - py);
        q1 = newp; Point(q1) = {x0, y0, -Ht - 1e-3};
        q2 = newp; Point(q2) = {x1, y1, -Ht - 1e-3};
        q3 = newp; Point(q3) = {x1, y1, 1e-3};
        q4 = newp; Point(q4) = {x0, y0, 1e-3};
        l1 = newc; Line(l1) = {q1, q2};
        l2 = newc; Line(l2) = {q2, q3};
        l3 = newc; Line(l3) = {q3, q4};
        l4 = newc; Line(l4) = {q4, q1};
        cl = newcl; Curve Loop(cl) = {l1, l2, l3, l4};
        t = news; Plane Surface(t) = {cl};
        If (seg == 0)
          d() = BooleanIntersection{ Surface{t}; Delete; }{ Volume{core()}; };
        Else
          d() = BooleanIntersection{ Surface{t}; Delete; }{ Volume{body}; };
          d() = BooleanDifference{ Surface{d()}; Delete; }{ Volume{core()}; };
        EndIf
        rays() += d();
      EndFor
    EndIf
  EndFor
EndFor
BooleanFragments{ Volume{body}; Delete; }{ Volume{col(), core()}; Surface{diag(), rays()}; Delete; }
// the ellipsoid (Ry > 0): the whole sample stretched by sy along y (its lateral surface is then
// an elliptic cylinder of semi-axes Rc, sy Rc)
If (sy != 1)
  Dilate {{0, 0, 0}, {1, sy, 1}} { Volume{:}; }
EndIf
// cells per curve (from the unstretched coordinates x, y / sy): vertical (top to bottom) nz
// cells growing from lc_contact, column edges lc_contact, arcs on the cap base and the lateral surface one per ray, radial from the
// column to the cap base growing from lc_contact, from there to Rc about lc
nz = Ceil(Log(1 + Ht * (growth - 1) / lc_contact) / Log(growth));
n1 = Ceil(Log(1 + (a - b) * (growth - 1) / lc_contact) / Log(growth));
n2 = Ceil((Rc - a) / lc);
cc() = Curve{:};
For i In {0 : #cc() - 1}
  ends() = Boundary{ Curve{cc(i)}; };
  p0() = Point{Abs(ends(0))};
  p1() = Point{Abs(ends(1))};
  p0(1) /= sy;
  p1(1) /= sy;
  r0 = Hypot(p0(0), p0(1));
  r1 = Hypot(p1(0), p1(1));
  If (Fabs(p0(0) - p1(0)) < e && Fabs(p0(1) - p1(1)) < e)
    Transfinite Curve{cc(i)} = nz + 1 Using Progression (p0(2) > p1(2) ? growth : 1 / growth);
  ElseIf (Fabs(p0(0)) < b + e && Fabs(p0(1)) < b + e && Fabs(p1(0)) < b + e && Fabs(p1(1)) < b + e)
    Transfinite Curve{cc(i)} = Round(Hypot(p1(0) - p0(0), p1(1) - p0(1)) / lc_contact) + 1;
  ElseIf (Fabs(r0 - r1) < e)
    dth = Fabs(Atan2(p1(1), p1(0)) - Atan2(p0(1), p0(0)));
    dth = dth > Pi ? 2 * Pi - dth : dth;
    Transfinite Curve{cc(i)} = Round(dth / (Pi / 4) * N / 2) + 1;
  ElseIf (r0 < a - e || r1 < a - e)
    Transfinite Curve{cc(i)} = n1 + 1 Using Progression (r0 < r1 ? growth : 1 / growth);
  Else
    Transfinite Curve{cc(i)} = n2 + 1;
  EndIf
EndFor
Transfinite Surface{:};
Recombine Surface{:};
Transfinite Volume{:};
bottom() = Surface In BoundingBox{-2 * Rc, -2 * Rc, -Ht - e, 2 * Rc, 2 * Rc, -Ht + e};
sym() = Surface In BoundingBox{-2 * Rc, -e, -2 * Ht, 2 * Rc, e, e};
contact() = Surface In BoundingBox{-a - 1e-6, -a - 1e-6, -h - 1e-6, a + 1e-6, a + 1e-6, 1e-6};
contact() -= sym();
free() = Abs(CombinedBoundary{ Volume{:}; });
free() -= bottom();
free() -= sym();
free() -= contact();
Physical Surface("bottom") = {bottom()};
If (half)
  Physical Surface("symmetry") = {sym()};
EndIf
Physical Surface("contact") = {contact()};
Physical Surface("free") = {free()};
Physical Volume("body") = {Volume{:}};

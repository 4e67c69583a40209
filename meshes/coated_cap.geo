// PDMS cap of theory.md section 1 with a soft coating: the cap (radius R, height h) carries a layer
// of thickness t (physical volume "coating") on a "substrate" (the rest of the cap and the
// cylinder, radius Rc, height H); bind each to its own [[material]].  Summit at the origin, body
// in z <= 0, half model y >= 0 when half = 1.  All-hex mesh: tetrahedra of size lc_coat in the
// coating (lc_contact within r_contact of the summit), lc elsewhere, each split into four hexes.
SetFactory("OpenCASCADE");
DefineConstant[
  R = {9.42e-3, Name "R"}, h = {2e-3, Name "h"}, Rc = {15e-3, Name "Rc"}, H = {6e-3, Name "H"},
  t = {0.2e-3, Name "t"},
  lc = {3e-3, Name "lc"}, lc_coat = {0.6e-3, Name "lc_coat"},
  lc_contact = {0.4e-3, Name "lc_contact"}, r_contact = {2e-3, Name "r_contact"},
  half = {1, Name "half"}
];
Cylinder(1) = {0, 0, -(H + h), 0, 0, H, Rc};
Sphere(2) = {0, 0, -R, R};
Cylinder(3) = {0, 0, -h, 0, 0, h, Rc};
Sphere(5) = {0, 0, -R, R - t};
Cylinder(6) = {0, 0, -h, 0, 0, h, Rc};
BooleanIntersection(4) = { Volume{2}; Delete; }{ Volume{3}; Delete; };   // the cap
BooleanIntersection(7) = { Volume{5}; Delete; }{ Volume{6}; Delete; };   // the cap under the coating
BooleanDifference(8) = { Volume{4}; Delete; }{ Volume{7}; };             // the coating
BooleanUnion(9) = { Volume{1}; Delete; }{ Volume{7}; Delete; };          // the substrate
v() = Volume{:};
If (half)
  Box(10) = {-2 * Rc, 0, -2 * (H + h), 4 * Rc, 2 * Rc, 4 * (H + h)};
  BooleanIntersection{ Volume{v()}; Delete; }{ Volume{10}; Delete; }
EndIf
Coherence;
e = 1e-6;
a = Sqrt(2 * R * h - h * h);
bottom() = Surface In BoundingBox{-2 * Rc, -2 * Rc, -(H + h) - e, 2 * Rc, 2 * Rc, -(H + h) + e};
sym() = Surface In BoundingBox{-2 * Rc, -e, -2 * (H + h), 2 * Rc, e, e};
outer() = Abs(CombinedBoundary{ Volume{:}; });
contact() = Surface In BoundingBox{-a - e, -a - e, -h - e, a + e, a + e, e};
contact() -= sym();
contact2() = contact();
contact2() -= outer();            // the coating/substrate interface is no boundary
contact() -= contact2();
free() = outer();
free() -= bottom();
free() -= sym();
free() -= contact();
coat() = Volume In BoundingBox{-a - e, -a - e, -h - e, a + e, a + e, e};
sub() = Volume{:};
sub() -= coat();
Physical Surface("bottom") = {bottom()};
If (half)
  Physical Surface("symmetry") = {sym()};
EndIf
Physical Surface("contact") = {contact()};
Physical Surface("free") = {free()};
Physical Volume("coating") = {coat()};
Physical Volume("substrate") = {sub()};
Field[1] = Ball;
Field[1].Radius = r_contact;
Field[1].Thickness = r_contact;
Field[1].VIn = lc_contact;
Field[1].VOut = lc;
Field[2] = Constant;
Field[2].VolumesList = {coat()};
Field[2].VIn = lc_coat;
Field[2].VOut = lc;
Field[3] = Min;
Field[3].FieldsList = {1, 2};
Background Field = 3;
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
Mesh.SubdivisionAlgorithm = 2;
